"""Client plumbing shared by the interactive faces (the REPL, the web page, teleoperation).

``connection`` opens a :class:`~cartesio_cli.client.connection.Link` to a controller (one
built here, or a ROS 2 server) and hands out a client per face; ``streaming`` picks the
fire-and-forget path for references sent many times a second. The faces import these and
never each other's plumbing.
"""
