"""What the three programs' command lines share, in the standard library only: options whose
default comes from an environment variable (:mod:`ephe.cli.options`), logging
(:mod:`ephe.cli.logs`), and a clear word when an extra is not installed
(:mod:`ephe.cli.extras`). The exit statuses are :mod:`ephe.contract.exits`."""
