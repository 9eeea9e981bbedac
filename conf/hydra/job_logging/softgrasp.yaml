# The run's logging (chosen in conf/config.yaml's defaults: override hydra/job_logging).
# Warnings and errors go to stderr, one line each, as the commands print theirs
# ("softgrasp: warning: ..."; a traceback only into the file). Everything from INFO up goes to
# run.log in the run's folder, which is created at the first record only (delay): a run that
# logs nothing leaves no empty log file.
version: 1
formatters:
  console:
    (): softgrasp.__main__.LogFormatter
  file:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
handlers:
  console:
    class: logging.StreamHandler
    formatter: console
    stream: ext://sys.stderr
    level: WARNING
  file:
    class: logging.FileHandler
    formatter: file
    filename: ${hydra.runtime.output_dir}/run.log
    delay: true
loggers:
  hydra.utils:  # logs each import error of a _target_ it then raises: softgrasp says that in one line
    handlers: [file]
    propagate: false
root:
  level: INFO
  handlers: [console, file]
disable_existing_loggers: false
