"""The models bundled with thermbench (``thermbench/data/models``) and finding one by name.

Deliberately not here: checking a model (``contract``) or running one (``runner``).
"""

from __future__ import annotations

from pathlib import Path

from thermbench.errors import InputError

#: Where the bundled models live; ``DEFAULT`` there names the default one.
MODELS_DIR = Path(__file__).resolve().parents[1] / 'data' / 'models'


def resolve_model(name: str | Path | None) -> Path:
    """A model file from a path, a bundled model's name, or None for the bundled default.

    Raises:
        InputError: No such file or bundled model, or no bundled default.

    """
    bundled = sorted(p.stem for p in MODELS_DIR.glob('*.onnx'))
    if name is None:
        default = MODELS_DIR / 'DEFAULT'
        if not default.is_file():
            msg = 'thermbench ships no default depth model here; pass --model FILE.onnx'
            raise InputError(msg)
        name = default.read_text(encoding='utf-8').strip()
    path = Path(name)
    if path.is_file():
        return path
    candidate = MODELS_DIR / f'{name}.onnx'
    if candidate.is_file():
        return candidate
    msg = (
        f'model {name}: no such file and no bundled model of that name (bundled: '
        f'{", ".join(bundled) or "none"})'
    )
    raise InputError(msg)
