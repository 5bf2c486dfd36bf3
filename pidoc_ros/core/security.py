"""Whether the DDS-Security that ROS_SECURITY_ENABLE asks for can be had, decided before rcl
is asked, by its own rules (rcl/src/rcl/security.c) and rmw_fastrtps's
(rmw_fastrtps_shared_cpp/src/participant.cpp): rcl says "error not set" for a missing
keystore, and a Fast DDS built without DDS-Security (the PyPI wheels') refuses only once a
node is being made, in three lines (docs/several_machines.md)."""
from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

DOCS = "docs/several_machines.md"
# rmw_dds_common::get_security_files, as rmw_fastrtps asks (file:// only): the enclave's
# files that must be there (crl.pem may)
ENCLAVE_FILES = ("identity_ca.cert.pem", "cert.pem", "key.pem", "permissions_ca.cert.pem",
                 "governance.p7s", "permissions.p7s")
# the refusal that rmw_fastrtps holds only when built without DDS-Security (HAVE_SECURITY)
NO_SECURITY = b"This Fast DDS version doesn't have the security libraries"
FASTRTPS_RMWS = ("rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
FASTRTPS_LIBRARY = "librmw_fastrtps_shared_cpp.so"


class Insecure(NamedTuple):
    why: str            # why security cannot be had, one line
    refused: bool       # rcl or Fast DDS refuses to start; else it goes on unsecured


def why_insecure(environ: Mapping[str, str], enclave: str,
                 dds_security: bool) -> Insecure | None:
    """Why the security asked for cannot be had; None where none is asked (rcl reads exactly
    ROS_SECURITY_ENABLE=true) or it can be had. `enclave` is the --enclave ros-arg ("/"
    without); `dds_security`, whether the middleware has DDS-Security at all."""
    if environ.get("ROS_SECURITY_ENABLE") != "true":
        return None
    enforce = environ.get("ROS_SECURITY_STRATEGY") == "Enforce"      # else Permissive
    anyway = "" if dds_security else ", and this Fast DDS has no DDS-Security anyway"
    keystore = environ.get("ROS_SECURITY_KEYSTORE", "")
    if not keystore:
        return Insecure(f"ROS_SECURITY_KEYSTORE is not set{anyway}", enforce)
    name = environ.get("ROS_SECURITY_ENCLAVE_OVERRIDE") or enclave
    # rcl's exact lookup: it drops the name's first character, the leading "/" it expects
    directory = f"{keystore}/enclaves" + ("" if name == "/" else f"/{name[1:]}")
    if not os.path.isdir(directory):
        return Insecure(f"the keystore {keystore} has no enclave {name} ({directory} is not "
                        f"a directory){anyway}", enforce)
    if not dds_security:
        return Insecure("this Fast DDS has no DDS-Security (built without it, as the PyPI "
                        "wheels' is)", True)
    missing = [f for f in ENCLAVE_FILES if not os.path.isfile(os.path.join(directory, f))]
    if missing:
        return Insecure(f"the enclave {directory} lacks {', '.join(missing)}", enforce)
    return None


def middleware_has_security(environ: Mapping[str, str]) -> bool:
    """False only where the rmw_fastrtps that rcl will load, the first on LD_LIBRARY_PATH
    (where the wheels and a sourced ROS 2 put it), holds the refusal of a build without
    DDS-Security; any other middleware, or none found, is left to say for itself."""
    if (environ.get("RMW_IMPLEMENTATION") or FASTRTPS_RMWS[0]) not in FASTRTPS_RMWS:
        return True
    for directory in filter(None, environ.get("LD_LIBRARY_PATH", "").split(os.pathsep)):
        library = Path(directory, FASTRTPS_LIBRARY)
        if library.is_file():
            return NO_SECURITY not in library.read_bytes()
    return True


def security_refusal(program: str, enclave: str = "/") -> str | None:
    """What a process that joins the graph checks first: why it must not start, where rcl or
    Fast DDS would refuse later; else None, after one warning line where it goes on
    unsecured. It then goes on without ROS_SECURITY_ENABLE, unsecured as rcl would have gone
    on: that spares rcutils' nine lines of an error state left set, and the nodes a command
    starts a warning each."""
    insecure = why_insecure(os.environ, enclave, middleware_has_security(os.environ))
    if insecure is None:
        return None
    if insecure.refused:
        return f"cannot start secured, as ROS_SECURITY_ENABLE=true asks: {insecure.why} ({DOCS})"
    print(f"{program}: warning: running unsecured although ROS_SECURITY_ENABLE=true, as "
          f"ROS_SECURITY_STRATEGY is not Enforce: {insecure.why} ({DOCS})", file=sys.stderr,
          flush=True)
    del os.environ["ROS_SECURITY_ENABLE"]
    return None
