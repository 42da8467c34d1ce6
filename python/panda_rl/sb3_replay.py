"""An SB3 replay buffer pickled without the rows it has not filled. SB3 allocates all
`buffer_size` rows up front as zeros (about 350 MB for a 1M-row buffer on our tasks) and, until
the buffer is full, writes and samples only the rows below `pos`; so those rows of its number
arrays, padded back with zeros, restore the same buffer."""

import copy
import pickle

import numpy as np

FORMAT = "panda_rl.compact_replay.1"


def _is_rows(value, n):
    # Numbers only: an object array (HER's infos) holds a fresh {} per row, not zeros.
    return isinstance(value, np.ndarray) and value.dtype != object and value.ndim > 0 \
        and value.shape[0] == n


def pack(buf):
    """The buffer's pickle, its per-row arrays cut to the filled rows when it is not full."""
    n = buf.buffer_size
    if buf.full or getattr(buf, "optimize_memory_usage", False):
        return pickle.dumps(buf, protocol=pickle.HIGHEST_PROTOCOL)
    part, shapes = copy.copy(buf), {}
    for name, value in vars(buf).items():
        if _is_rows(value, n):
            shapes[name] = value.shape
            setattr(part, name, value[: buf.pos])
        elif isinstance(value, dict) and value and all(_is_rows(v, n) for v in value.values()):
            shapes[name] = {k: v.shape for k, v in value.items()}
            setattr(part, name, {k: v[: buf.pos] for k, v in value.items()})
    return pickle.dumps({"format": FORMAT, "buffer": part, "shapes": shapes},
                        protocol=pickle.HIGHEST_PROTOCOL)


def _padded(part, shape):
    full = np.zeros(shape, dtype=part.dtype)
    full[: len(part)] = part
    return full


def unpack(data):
    """The buffer `pack` saved (or a plain pickle of one, as checkpoints before it held)."""
    saved = pickle.loads(data)
    if not (isinstance(saved, dict) and saved.get("format") == FORMAT):
        return saved
    buf = saved["buffer"]
    for name, shape in saved["shapes"].items():
        value = getattr(buf, name)
        if isinstance(shape, dict):
            setattr(buf, name, {k: _padded(value[k], s) for k, s in shape.items()})
        else:
            setattr(buf, name, _padded(value, shape))
    return buf
