"""Sweeps: a multirun's job folders to one table, a report of it, the end-of-sweep callback.

- :mod:`.summary`: ``collect(sweep_dir) -> DataFrame`` and ``write_summary``;
- :mod:`.callback`: the Hydra callback registered in ``conf/config.yaml`` (``hydra.callbacks``);
- :mod:`.report`: ``python -m softgrasp report <sweep folder>``.

Nothing is imported here, so the CLI and Hydra load only what they use.
"""

__all__: list[str] = []
