"""Policies on disk: the versioned artifact directory, the JSON table export, and `TablePolicy`,
the one reader of both.

`policies.artifacts.torch_export` (torch) is imported on its own."""

from policies.artifacts.artifact import ArtifactError, PolicyArtifact, read_artifact, write_artifact
from policies.artifacts.table import table_document, write_table
from policies.artifacts.table_policy import TableError, TablePolicy

__all__ = [
    "ArtifactError", "PolicyArtifact", "TableError", "TablePolicy", "read_artifact", "table_document",
    "write_artifact", "write_table",
]
