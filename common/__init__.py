"""The common base below every stage: what the stages and tools share, each fact declared once.

- ``settings``: how a setting is declared (its flag, help, choices, environment variable, whether it
  changes outputs), beside the field of its stage's config that holds it;
- ``command``: what every command shares: the exit statuses, the argument parser, how a process starts
  and ends;
- ``status``: the status kinds a frame's row can carry, every stage's;
- ``cache``: the project's cache folder;
- ``horizon``: the rows above the horizon, which both networks' masks clear;
- ``pixels``: a mask's non-zero pixels, quickly.

Nothing here imports a stage.
"""
