"""Install the extension zip (argv[1]) into the user repository of this HOME, enable it, save preferences."""

import sys

import _common
import bpy

op = bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo="user_default", enable_on_install=True)
enabled = _common.EXTENSION_MODULE in bpy.context.preferences.addons
bpy.ops.wm.save_userpref()
_common.report({"operator": sorted(op), "enabled": enabled})
