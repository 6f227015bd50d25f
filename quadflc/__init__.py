"""The ``quadflc`` command line (``quadflc --help``): :mod:`quadflc.cli` defines the command group,
:mod:`quadflc.common` what its subcommands share.  The library itself is :mod:`quad_env`."""
