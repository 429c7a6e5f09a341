"""The game: the YAML file format, its loading with line numbers, the safe expression compiler,
compilation into vectorized kernels and rewards, and the compiled game object.

Modules: :mod:`.schema` (pydantic models of the file), :mod:`.yamlload` (line-aware YAML),
:mod:`.expressions` (ast whitelist, never ``eval``), :mod:`.compile` (``load_game``,
``compile_game``), :mod:`.compiled` (``CompiledGame``, ``Team``). Depends on nothing else in
the package but :mod:`mftg_cli.errors`.
"""
