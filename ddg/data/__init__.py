"""The native grasp store (DESIGN.md §5), its queries and statistics, and the original DDG layout.

A store is a directory: ``meta/`` (info.json, objects.parquet), a Parquet index
(``index/scenes``, ``index/grasps``, one file per committed shard, merged by ``compact``) and
zarr v3 arrays per shard (``arrays/<shard>.zarr``); the full drawing is in
:class:`Dataset`'s module. Write with :class:`DatasetWriter` (one atomic shard per scene,
resumable), read with :meth:`Dataset.open`, convert with :func:`import_ddg` / :func:`export_ddg`.
"""

from ddg.data._browse import (
    ANY,
    BROWSE_SORTS,
    EXPORT_LIMIT,
    BrowsePage,
    BrowseResult,
    BrowseTotals,
    Condition,
    CsvExport,
    browse,
    browse_conditions,
    browse_page,
    browse_scenes,
    browse_totals,
    conditions_where,
    explain_empty,
    export_csv,
    stored_em_columns,
)
from ddg.data._compact import compact
from ddg.data._dataset import Dataset
from ddg.data._ddg_layout import export_ddg, import_ddg
from ddg.data._frames import ddg_view_matrix, from_ddg_view, to_ddg_view, to_frame
from ddg.data._layout import FORMAT, FORMAT_VERSION
from ddg.data._query import QUERY_COLUMNS, query_grasps, store_stats
from ddg.data._records import GraspRecord
from ddg.data._schema import (
    EM_SCORE_COLUMNS,
    GRASP_BITS,
    GRASPS_SCHEMA,
    OBJECTS_SCHEMA,
    SCENES_SCHEMA,
    grasp_id,
)
from ddg.data._stats import STATS_COLUMNS, format_stats, stats
from ddg.data._where import sql_literal, where_sql
from ddg.data._writer import N_WAYPOINTS, DatasetWriter

__all__ = [
    "EM_SCORE_COLUMNS",
    "ANY",
    "BROWSE_SORTS",
    "EXPORT_LIMIT",
    "FORMAT",
    "FORMAT_VERSION",
    "GRASPS_SCHEMA",
    "GRASP_BITS",
    "N_WAYPOINTS",
    "OBJECTS_SCHEMA",
    "QUERY_COLUMNS",
    "SCENES_SCHEMA",
    "STATS_COLUMNS",
    "BrowsePage",
    "BrowseResult",
    "BrowseTotals",
    "Condition",
    "CsvExport",
    "Dataset",
    "DatasetWriter",
    "GraspRecord",
    "browse",
    "browse_conditions",
    "browse_page",
    "browse_scenes",
    "browse_totals",
    "compact",
    "conditions_where",
    "ddg_view_matrix",
    "explain_empty",
    "export_csv",
    "export_ddg",
    "format_stats",
    "from_ddg_view",
    "grasp_id",
    "import_ddg",
    "query_grasps",
    "sql_literal",
    "stats",
    "store_stats",
    "stored_em_columns",
    "to_ddg_view",
    "to_frame",
    "where_sql",
]
