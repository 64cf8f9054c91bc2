"""The commands of `srs-drake`, one module per family, so that a command's options and
what it does are read in one place: common (the options and helpers several families
share), bench, run (run, list), analyze, campaign (sweep, tune, oracle), real_arm (the
parsers of robot-sim and control; their handlers live in tools.real_arm, which the
processes of a real arm also start), diagram. Each module adds its parsers with
`add_parsers(sub)`; `srs_drake.tools.cli` builds the parser from them and maps the errors
to exit codes."""
