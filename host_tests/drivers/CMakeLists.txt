# tests of drivers/ (ahrs_add_test(...))
