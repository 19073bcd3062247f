"""Files from outside and files we write: bounded reads, checked output paths, no NaN in any JSON."""

from policies.io.bounded_read import (
    InputFileError,
    check_regular_file,
    parse_json,
    read_bounded,
    read_json_document,
    read_json_file,
)
from policies.io.finite_json import dumps_finite, finite
from policies.io.writable import OutputPathError, check_writable_dir, check_writable_file

__all__ = [
    "InputFileError",
    "OutputPathError",
    "check_regular_file",
    "check_writable_dir",
    "check_writable_file",
    "dumps_finite",
    "finite",
    "parse_json",
    "read_bounded",
    "read_json_document",
    "read_json_file",
]
