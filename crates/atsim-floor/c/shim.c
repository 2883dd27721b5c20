/* Link shim for the verbatim reference loop `floor_sldemo.c` (beside this file): its `main`
 * renamed out of the way and its static `run` (one 30 s passing run, returns the final speed in
 * mph) exported for Rust. */
#define main atsim_floor_sldemo_main
#include "floor_sldemo.c"
#undef main

double atsim_floor_sldemo_run(void) { return run(); }
