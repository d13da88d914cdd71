# tests of packaging/ (ahrs_add_test(...))
