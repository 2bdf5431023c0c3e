#!/usr/bin/env python3
"""Makes pyrealsense2's extension module loadable by a process without Python.

The wheel's .so holds librealsense statically, plus the pybind11 glue that imports
`Py*`/`_Py*` symbols from the interpreter. Those imports are never called by the `rs2_*`
C API, but the dynamic loader refuses the file while they are unresolved. Marking each
undefined `Py*`/`_Py*` dynamic symbol STB_WEAK lets the loader bind them to 0 instead.

Usage: weaken_python_imports.py IN.so OUT.so   (prints how many symbols were weakened)
Standard library only; ELF64 little-endian (x86_64) only.
"""
import struct
import sys

STB_WEAK = 2
SHT_DYNSYM = 11
SHN_UNDEF = 0


def weaken(data: bytearray) -> int:
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise SystemExit("not a little-endian ELF64 file")
    (e_shoff,) = struct.unpack_from("<Q", data, 0x28)
    e_shentsize, e_shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = []
    for i in range(e_shnum):
        off = e_shoff + i * e_shentsize
        _name, sh_type, _flags, _addr, sh_offset, sh_size, sh_link, _info, _align, sh_entsize = (
            struct.unpack_from("<IIQQQQIIQQ", data, off)
        )
        sections.append((sh_type, sh_offset, sh_size, sh_link, sh_entsize))
    weakened = 0
    for sh_type, offset, size, link, entsize in sections:
        if sh_type != SHT_DYNSYM:
            continue
        str_off = sections[link][1]
        for sym in range(offset, offset + size, entsize or 24):
            st_name, st_info, _other, st_shndx = struct.unpack_from("<IBBH", data, sym)
            end = data.index(b"\0", str_off + st_name)
            name = bytes(data[str_off + st_name : end])
            if st_shndx == SHN_UNDEF and (name.startswith(b"Py") or name.startswith(b"_Py")):
                data[sym + 4] = (STB_WEAK << 4) | (st_info & 0xF)
                weakened += 1
    return weakened


def main() -> None:
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    with open(sys.argv[1], "rb") as f:
        data = bytearray(f.read())
    n = weaken(data)
    if n == 0:
        raise SystemExit(f"{sys.argv[1]}: no undefined Py* symbol found; is this the pyrealsense2 module?")
    with open(sys.argv[2], "wb") as f:
        f.write(data)
    print(f"weakened {n} Python imports -> {sys.argv[2]}")


if __name__ == "__main__":
    main()
