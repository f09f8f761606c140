"""The private APIs of other libraries the project still uses, each behind one adapter module.

Each test fails loudly, naming the library and its version, when the private API it checks
disappears or changes behaviour: then its adapter must follow the new version (or fall back
to the public API, which costs speed only).
"""

from __future__ import annotations

import numpy as np
import pytest
import viser

from console.viser_internals import broadcast_buffer_size, urdf_joint_frames
from estimators.promp.linalg import batched_cholesky_lower
from estimators.promp.numpy_kernels import KERNEL_NAME, batched_cholesky_kernel


def test_numpy_batched_cholesky_kernel_exists_and_matches_the_public_function() -> None:
    kernel = batched_cholesky_kernel()
    assert kernel is not None, f"numpy {np.__version__} has no {KERNEL_NAME}: estimators/promp/numpy_kernels.py must follow it"
    rng = np.random.default_rng(0)
    a = rng.normal(size=(15, 9, 9))
    spd = a @ a.transpose(0, 2, 1) + 9 * np.eye(9)
    assert np.array_equal(kernel(spd), np.linalg.cholesky(spd)), (
        f"numpy {np.__version__}: {KERNEL_NAME} disagrees with np.linalg.cholesky"
    )
    bad = spd.copy()
    bad[3] = -np.eye(9)
    with np.errstate(invalid="ignore"):
        assert np.isnan(kernel(bad)[3]).any(), f"numpy {np.__version__}: {KERNEL_NAME} no longer marks a failed factor with NaN"
    with pytest.raises(np.linalg.LinAlgError):
        batched_cholesky_lower(bad)  # the adapter's caller still names the failure


def test_viser_urdf_joint_frames_are_where_the_scene_reads_them() -> None:
    from viser.extras import ViserUrdf

    from console.scene import load_baxter_urdf

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        urdf = ViserUrdf(
            server, load_baxter_urdf(light=True), root_node_name="/baxter", load_meshes=False, load_collision_meshes=True
        )
        pairs = urdf_joint_frames(urdf)
        assert pairs is not None, (
            f"viser {viser.__version__}: ViserUrdf._joint_map_values / _joint_frames are gone (console/viser_internals.py)"
        )
        names = {joint.name for joint, _ in pairs}
        assert {f"right_{s}" for s in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")} <= names, (
            f"viser {viser.__version__}: joint frames no longer cover the arm"
        )
        assert all(isinstance(handle, viser.FrameHandle) for _, handle in pairs), (
            f"viser {viser.__version__}: joint frames are not FrameHandles"
        )
        size = broadcast_buffer_size(server)
        assert size is not None, (
            f"viser {viser.__version__}: _websock_server._broadcast_buffer.message_from_id is gone (console/viser_internals.py)"
        )
        assert size > 0  # the URDF's nodes are kept for clients that connect later
    finally:
        server.stop()


def test_viser_still_serves_through_the_websockets_call_the_token_gate_wraps() -> None:
    from console.access import serve_with_token

    with serve_with_token("token-for-this-test") as wrapped:
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        assert wrapped[0], (
            f"viser {viser.__version__} no longer starts through websockets.asyncio.server.serve: console/access.py must follow it"
        )
    finally:
        server.stop()
