add_library(ahrs_hal_linux STATIC
  src/placeholder.cpp
)
target_include_directories(ahrs_hal_linux PUBLIC include)
target_link_libraries(ahrs_hal_linux PUBLIC ahrs_hal PRIVATE ahrs_warnings)
if(AHRS_HAVE_GPIOD)
  target_compile_definitions(ahrs_hal_linux PUBLIC AHRS_HAVE_GPIOD=1)
  target_link_libraries(ahrs_hal_linux PRIVATE ${GPIOD_LIBRARY})
endif()
