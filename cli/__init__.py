"""``roadconf``, the one command line of the project, above every package: its subcommands call the
job (``job.run_command``), the tools (``evaluation``, ``training``, ``synthetic``) and ``inference``'s
checkpoint commands, each of which only parses and calls."""
