# tests of firmware/tools (replay, tune, eval, metrics, golden replay)
