"""The controller run on frames: `pipeline` (a network's masks into the controller, frame by frame, as `control`,
`control-eval`, `simulate`, `predict` and the ROS node run it) and the commands that run it over files: `sequence`
(`vinetrain control`), `table2` (`vinetrain control-eval`), with `inputs` (the frames they read) and `loop_times`.
The controllers themselves, pure and without files, are the package above (`vinetrain.control`)."""
