"""ProxSuite's portable build, so that a solve depends on its numbers alone.

ProxSuite ships three builds and picks the widest the CPU runs (AVX-512, AVX2,
else the portable SSE2 one).  The vectorised builds split each vector into an
unaligned head and full packets, and where the allocator happened to place the
solver's work arrays moved the last bit of an answer: the same tick solved after
other allocations came out one ulp apart, a 20 s arena run drifted by
millimetres, and a study's rows depended on which worker ran which run and on
the machine's instruction set.  The portable build's packets (16 bytes) match
every allocation's alignment, and measured no slower on the herding QPs (a few
to a few hundred variables).

The build is chosen by answering ProxSuite's own question ("which instruction
sets?") with "none" while it loads; nothing else of the package is changed.
"""

from __future__ import annotations

import logging
import sys
import types

LOG = logging.getLogger(__name__)
#: The module ProxSuite loads when no vector instruction set is reported.
PORTABLE = 'proxsuite.proxsuite_pywrap'


def _load():
    if 'proxsuite' not in sys.modules:
        probe = types.ModuleType('proxsuite.instructionset')
        probe.has_AVX2 = probe.has_AVX512F = lambda: False
        sys.modules[probe.__name__] = probe
        try:
            import proxsuite
        finally:
            del sys.modules[probe.__name__]
        if getattr(proxsuite, 'instructionset', None) is probe:
            del proxsuite.instructionset
    module = sys.modules['proxsuite']
    loaded = getattr(getattr(module, '_submodule', None), '__name__', PORTABLE)
    if loaded != PORTABLE:
        LOG.warning(
            'proxsuite was imported before herding_ros and loaded %s: solves may '
            'differ in their last bits with memory layout and CPU',
            loaded,
        )
    return module


proxsuite = _load()


def build() -> str:
    """The name of the ProxSuite build in use (PORTABLE unless imported elsewhere first)."""
    return getattr(getattr(proxsuite, '_submodule', None), '__name__', PORTABLE)
