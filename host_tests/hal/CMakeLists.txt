# tests of hal/ (ahrs_add_test(...))
