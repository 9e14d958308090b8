"""cardiomesh's built-in plugins, registered through the ``cardiomesh.plugins``
entry points like any third party's.  A plugin module imports ``cardiomesh_cli``
(the public API), never another plugin, and no heavy library at import time."""
