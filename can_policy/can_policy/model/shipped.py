"""
Shipped modules: trained checkpoints that come with can_policy, found by name.

A module is named by a checkpoint path (``runs/x/final``, with or without ``.safetensors`` or
``.json``) or by the name of a shipped module (``point_mass_base``). Shipped modules live in
``can_policy/models/`` of the source tree and install to ``share/can_policy/models``; the
installed copy is looked up through the ament index when it is available.
"""

from pathlib import Path


from can_policy.model.checkpoint import checkpoint_stem, CheckpointNotFound, METADATA_SUFFIX

SOURCE_MODELS = Path(__file__).resolve().parents[1] / 'models'
"""can_policy/models of the source tree (also what a symlink install points at)."""


def model_dirs() -> list[Path]:
    """Folders that hold shipped modules, installed share first."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory('can_policy')) / 'models')
    except Exception:  # no ament index (plain pip install) or package not installed
        pass
    dirs.append(SOURCE_MODELS)
    return [d for d in dirs if d.is_dir()]


def shipped_names() -> list[str]:
    """Names of every shipped module."""
    names: set[str] = set()
    for folder in model_dirs():
        names.update(p.stem for p in folder.glob('*' + METADATA_SUFFIX))
    return sorted(names)


def resolve_module(name_or_path: str) -> Path:
    """Return the checkpoint stem for a shipped name or a path; raise CheckpointNotFound."""
    stem = checkpoint_stem(name_or_path)
    if stem.with_name(stem.name + METADATA_SUFFIX).is_file():
        return stem
    if '/' not in name_or_path:
        for folder in model_dirs():
            candidate = folder / stem.name
            if candidate.with_name(candidate.name + METADATA_SUFFIX).is_file():
                return candidate
    raise CheckpointNotFound(
        f'no module {name_or_path!r}: not a checkpoint path, and not a shipped module '
        f'(shipped: {", ".join(shipped_names()) or "none"})')
