"""Reading and writing files for the mission modules: the public :mod:`cvtplan.runtime.files`
(one implementation for every package), under the names these modules import."""
from __future__ import annotations

from cvtplan.runtime.files import (  # noqa: F401  (re-exported)
    MAX_CONFIG_BYTES,
    MAX_LOG_BYTES,
    MAX_MISSION_CSV_BYTES,
    MAX_MISSION_TOML_BYTES,
    atomic_output,
    check_input_file,
    check_output_dir,
    check_output_file,
    decode_utf8,
    open_input,
    read_bytes,
    toml_loads,
    write_text_atomic,
)
