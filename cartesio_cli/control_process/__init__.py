"""The control process: one process owns the robot model, the controller, the feedback
modules and the backend, and runs the loop on absolute deadlines (:mod:`.core`); everything
else reaches it through :mod:`cartesio_cli.realtime`. See ``docs/runtime.md``."""
