"""The command-line tools, one module each with ``main(argv, prog)``: ``skills run``, ``skills
teach``, ``skills train``, ``skills evaluate``, ``skills bench`` (and ``tools/<name>.py`` in a
clone)."""
