"""Compares the ctypes mirror with the Rust layout printed by `netinspect abi --json` (stdin).
Exit 0 when every size, alignment, field offset and type name matches."""
import ctypes
import json
import sys

import netinspect_abi as abi


def main() -> int:
    rust = json.load(sys.stdin)
    errors = []
    for name, lay in rust["layout"].items():
        cls = abi.STRUCTS.get(name)
        if cls is None:
            errors.append(f"{name}: missing in netinspect_abi.py")
            continue
        if ctypes.sizeof(cls) != lay["size"]:
            errors.append(f"{name}: size python {ctypes.sizeof(cls)} != rust {lay['size']}")
        if ctypes.alignment(cls) != lay["align"]:
            errors.append(f"{name}: align python {ctypes.alignment(cls)} != rust {lay['align']}")
        py_fields = [f[0] for f in cls._fields_]
        rust_fields = [f["name"] for f in lay["fields"]]
        if py_fields != rust_fields:
            errors.append(f"{name}: fields python {py_fields} != rust {rust_fields}")
        for f in lay["fields"]:
            if hasattr(cls, f["name"]):
                off = getattr(cls, f["name"]).offset
                if off != f["offset"]:
                    errors.append(f"{name}.{f['name']}: offset python {off} != rust {f['offset']}")
    for name, tn in rust["type_names"].items():
        if abi.TYPE_NAMES.get(name) != tn:
            errors.append(f"{name}: type name python {abi.TYPE_NAMES.get(name)} != rust {tn}")
    for e in errors:
        print(e)
    print(f"{len(rust['layout']) - len(errors)} passed, {len(errors)} failed")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
