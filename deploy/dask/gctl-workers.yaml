# Dask settings for workers that run gctl's Monte Carlo jobs (analysis.executor.WORKER_CONFIG applies
# the same to the LocalCluster that `--executor dask-local` starts). Use it with
#   DASK_CONFIG=deploy/dask .venv/bin/dask worker tcp://HOST:8786 ...
distributed:
  nanny:
    pre-spawn-environ:
      # Dask sets 65536, which pins glibc's mmap threshold: the Monte Carlo jobs run ~45 %
      # slower (every temporary array over 128 kB becomes a fresh mmap). null unsets it.
      MALLOC_TRIM_THRESHOLD_: null
  worker:
    profile:
      enabled: false  # the statistical profiler samples every thread each 10 ms under the GIL
  admin:
    # The event-loop tick and the system monitor only feed warnings and the dashboard.
    tick:
      interval: 500ms
    system-monitor:
      interval: 5s
