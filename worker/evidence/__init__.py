"""Evidence inside containers: forensic disk images (EWF, raw/dd, split) and archives.

Read-only access shared by ingest (walk and hash) and the worker (re-open one file
by its SPEC §2 path ``<container>!/<partition>/<path inside>``). Nothing here mounts,
extracts to disk or writes; it imports neither the plugin nor the database.
"""
