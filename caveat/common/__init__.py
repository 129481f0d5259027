"""The small modules every layer shares: ``runtime`` (device, precision, seeds, progress bars, file
locks), ``tasks`` (the task table), ``parallel`` (one runner, a local process pool or Ray, for collection,
evaluation and the expert's quality run), ``sweep`` (Hydra multirun's job folders and sweep summary),
``exports`` (the packages' lazy public names) and ``files`` (outputs checked writable first and written
whole or not at all)."""
