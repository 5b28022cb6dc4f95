"""Reading and writing files for the mission modules: the public :mod:`cvtplan.models.files`
(one implementation for every package), under the names these modules import."""
from __future__ import annotations

from cvtplan.models.files import (  # noqa: F401  (re-exported)
    atomic_output,
    check_output_dir,
    check_output_file,
    decode_utf8,
    read_bytes,
    write_text_atomic,
)
