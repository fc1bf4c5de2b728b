import os

os.environ.setdefault("MPLBACKEND", "Agg")

import importlib.util  # noqa: E402
import shutil  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from gsp_drake.geometry import GspGeometry  # noqa: E402
from gsp_drake.kinematics import Workspace, sample_poses  # noqa: E402

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"
CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
# Headless, software GL, and no network: a load from it would fail.
CHROMIUM_FLAGS = ["--headless=new", "--no-sandbox", "--disable-gpu",
                  "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--host-resolver-rules=MAP * ~NOTFOUND"]


def load_script(name):
    """A module of scripts/ (e.g. the model checks the README's figures come from)."""
    spec = importlib.util.spec_from_file_location(f"gsp_scripts_{name}", SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def geometry():
    return GspGeometry.default()


@pytest.fixture(scope="session")
def poses(geometry):
    """200 admissible workspace poses (position, quaternion)."""
    return sample_poses(geometry, Workspace(), 200, np.random.default_rng(42))


@pytest.fixture(scope="session")
def other_geometry():
    """A different 6-6 platform: a 3-3-like layout with radii 0.8 / 0.35 m, other masses."""
    angles_a = np.deg2rad([-15, 15, 105, 135, 225, 255])
    angles_b = np.deg2rad([-45, 45, 75, 165, 195, 285])
    a = np.column_stack([0.8 * np.cos(angles_a), 0.8 * np.sin(angles_a), np.zeros(6)])
    b = np.column_stack([0.35 * np.cos(angles_b), 0.35 * np.sin(angles_b), np.zeros(6)])
    return GspGeometry(base_points=a, platform_points=b, home_position=[0, 0, 0.9],
                       platform_mass=3.0, stroke_limits=[0.8, 1.3])


@pytest.fixture(scope="module")
def browser(request):
    """Debian's headless Chromium (selenium), the network cut off, its console logged; the
    window ``BROWSER_WINDOW`` of the test module ("1280,900" if it names none). Skipped
    without Chromium, failed under CI (``.ci/run`` installs it)."""
    if not (CHROMIUM and CHROMEDRIVER):
        message = "Debian's chromium and chromium-driver are needed (.ci/run installs them)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    window = getattr(request.module, "BROWSER_WINDOW", "1280,900")
    for flag in [*CHROMIUM_FLAGS, f"--window-size={window}"]:
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def dask_client():
    """A Dask client on a local cluster of one single-threaded worker process."""
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    with Client(cluster) as client:
        yield client
    cluster.close()
