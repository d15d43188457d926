"""Commands of ``bin/pyramid`` other than ``test`` and ``bench`` (each module has a COMMAND_NAME)."""
