// The subcommands of the one program `ahrs`. Each takes the arguments after its name
// (argv[0] is "ahrs <command>") and returns the process exit code:
// 0 success, 1 runtime failure, 2 usage or input error.
#pragma once

namespace ahrs::firmware {

int cmd_run(int argc, char** argv);     // firmware/run:   the timed loop on a device
int cmd_replay(int argc, char** argv);  // firmware/tools: sample replay + metrics
int cmd_tune(int argc, char** argv);    // firmware/tools: compensator / EKF parameter fitting
int cmd_eval(int argc, char** argv);    // firmware/tools: tables over a folder of recordings
int cmd_bench(int argc, char** argv);   // firmware/tools: estimator step cost
int cmd_calibrate(int argc, char** argv);  // firmware/tools: calibration fits from a recording
int cmd_params(int argc, char** argv);     // firmware/tools: the estimators' parameter tables

}  // namespace ahrs::firmware
