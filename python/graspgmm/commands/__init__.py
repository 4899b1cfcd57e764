"""The subcommands of ``graspgmm``: one module each, registered by :mod:`graspgmm.cli`."""
