# tests of core/ (ahrs_add_test(...))
