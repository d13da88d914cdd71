# tests of firmware/ (ahrs_add_test(...))
