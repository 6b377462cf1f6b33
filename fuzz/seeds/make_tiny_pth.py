"""Writes tiny.pth (and its pickle alone as tiny.pkl): a PyTorch zip checkpoint {"state_dict": {"conv.weight": [2, 1, 2, 2] f32,
"conv.bias": [2] f64}} in torch.save's format (data.pkl with persistent storage ids, one raw
file per storage, version, byteorder), without torch: the pickled globals are stand-ins with
torch's module and class names. A seed for the fuzzing harness (fuzz/)."""
import collections
import io
import pickle
import struct
import sys
import types
import zipfile

torch = types.ModuleType("torch")
utils = types.ModuleType("torch._utils")
sys.modules["torch"] = torch
sys.modules["torch._utils"] = utils


class FloatStorage:
    pass


class DoubleStorage:
    pass


FloatStorage.__module__ = DoubleStorage.__module__ = "torch"
torch.FloatStorage, torch.DoubleStorage = FloatStorage, DoubleStorage


def _rebuild_tensor_v2(*args):
    raise RuntimeError("stand-in")


_rebuild_tensor_v2.__module__ = "torch._utils"
utils._rebuild_tensor_v2 = _rebuild_tensor_v2


class Storage:
    def __init__(self, cls, key, values, fmt):
        self.cls, self.key, self.values, self.fmt = cls, key, values, fmt


class Tensor:
    def __init__(self, storage, size):
        self.storage, self.size = storage, size

    def __reduce__(self):
        stride, acc = [], 1
        for d in reversed(self.size):
            stride.insert(0, acc)
            acc *= d
        return (_rebuild_tensor_v2,
                (self.storage, 0, tuple(self.size), tuple(stride), False, collections.OrderedDict()))


class Pickler(pickle.Pickler):
    def persistent_id(self, obj):
        if isinstance(obj, Storage):
            return ("storage", obj.cls, obj.key, "cpu", len(obj.values))
        return None


w = Storage(FloatStorage, "0", [0.5, -1.0, 2.0, 0.25, 1.5, -0.5, 3.0, 0.0], "<f")
b = Storage(DoubleStorage, "1", [0.1, -0.2], "<d")
state = {"state_dict": collections.OrderedDict(
    [("conv.weight", Tensor(w, [2, 1, 2, 2])), ("conv.bias", Tensor(b, [2]))])}
buf = io.BytesIO()
Pickler(buf, protocol=2).dump(state)
out = sys.argv[1] if len(sys.argv) > 1 else "tiny.pth"
with open(out[:-4] + ".pkl", "wb") as f:
    f.write(buf.getvalue())
with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as z:
    z.writestr("tiny/data.pkl", buf.getvalue())
    z.writestr("tiny/byteorder", "little")
    for s in (w, b):
        z.writestr("tiny/data/" + s.key, b"".join(struct.pack(s.fmt, v) for v in s.values))
    z.writestr("tiny/version", "3\n")
