"""The interactive REPL: a Python prompt where each task of the controller is a variable.

``command`` is the ``cartesio repl`` command, ``tasks`` and ``poses`` the variables of the
prompt; the link to a local or remote controller is :mod:`cartesio_cli.client.connection`.
"""
