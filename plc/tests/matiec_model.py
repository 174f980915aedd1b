"""What MatIEC writes into LOCATED_VARIABLES.h for a program, modelled for the tests (MatIEC
itself is not on the package registries, so it stays out of CI).

beremiz/matiec's stage 4 (``generate_location_list_c`` over ``generate_c_vardecl_c`` in
``location_list_vf`` format) visits every global and located declaration in source order: a
located one gives a line ``__LOCATED_VAR(TYPE,__QX0_0,Q,X,0,0)``, a non-located global gives its
name in capitals with no separator and no newline (the quirk OpenPLC's fork removed). The model
was compared byte for byte with iec2c's output for the OpenPLC export (docs/plc-export.md).
"""

from __future__ import annotations

import re

from plc.runtime import ast as A

_LOCATION = re.compile(r"^%([IQM])([XBWDL]?)(\d+)(?:\.(\d+))?$")


def located_variables_h(unit: A.SourceFile) -> str:
    """LOCATED_VARIABLES.h as MatIEC writes it for one parsed file."""
    out: list[str] = []
    arrays = {}
    for td in unit.types:  # a named array type is written as MatIEC's __ARRAY_OF_<ELEM>_<N>
        spec = td.spec
        if isinstance(spec, A.ArrayTypeSpec) and isinstance(spec.element, A.NamedTypeSpec):
            n = 1
            for lo, hi in spec.ranges:
                n *= hi.value - lo.value + 1
            arrays[td.name.upper()] = f"__ARRAY_OF_{spec.element.name.upper()}_{n}"

    def decl(d: A.VarDecl, is_global: bool) -> None:
        if d.location:
            m = _LOCATION.match(d.location.upper())
            assert m, d.location
            io, size, addr, bit = m.group(1), m.group(2) or "X", m.group(3), m.group(4)
            name = f"__{io}{size}{addr}" + (f"_{bit}" if bit is not None else "")
            args = f"{io},{size},{addr}" + (f",{bit}" if bit is not None else "")
            tname = d.spec.name.upper() if isinstance(d.spec, A.NamedTypeSpec) else "?"
            tname = arrays.get(tname, tname)
            out.append(f"__LOCATED_VAR({tname},{name},{args})\n")
        elif is_global:
            out.extend(n.upper() for n, _ in d.names)

    for pou in unit.pous:
        for b in pou.var_blocks:
            for d in b.decls:
                decl(d, False)
    for c in unit.configurations:
        for b in c.var_blocks:
            for d in b.decls:
                decl(d, True)
        for r in c.resources:
            for b in r.var_blocks:
                for d in b.decls:
                    decl(d, True)
    return "".join(out)


# OpenPLC's glueVars.cpp includes the header twice with these macros (glue_generator.cpp)
GLUE_PRELUDE = """\
typedef unsigned char IEC_BOOL; typedef unsigned char IEC_BYTE; typedef unsigned short IEC_WORD;
typedef unsigned int IEC_DWORD; typedef unsigned long long IEC_LWORD; typedef signed char IEC_SINT;
typedef short IEC_INT; typedef int IEC_DINT; typedef long long IEC_LINT; typedef unsigned char IEC_USINT;
typedef unsigned short IEC_UINT; typedef unsigned int IEC_UDINT; typedef unsigned long long IEC_ULINT;
typedef float IEC_REAL; typedef double IEC_LREAL;
#define BOOL IEC_BOOL
#define BYTE IEC_BYTE
#define WORD IEC_WORD
#define DWORD IEC_DWORD
#define LWORD IEC_LWORD
#define SINT IEC_SINT
#define INT IEC_INT
#define DINT IEC_DINT
#define LINT IEC_LINT
#define USINT IEC_USINT
#define UINT IEC_UINT
#define UDINT IEC_UDINT
#define ULINT IEC_ULINT
#define REAL IEC_REAL
#define LREAL IEC_LREAL
#define __LOCATED_VAR(type, name, ...) type __##name;
#include "LOCATED_VARIABLES.h"
#undef __LOCATED_VAR
#define __LOCATED_VAR(type, name, ...) type* name = &__##name;
#include "LOCATED_VARIABLES.h"
#undef __LOCATED_VAR
int main(void) { return 0; }
"""
