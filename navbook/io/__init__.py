"""Data import: setup files, index strings, data files and master-sensor stepping.

The toolbox's data-generating layer (manual sections 1.4 and 2.2; exact rules in
``spec/ALGORITHMS.md`` section 3)::

    exp = navbook.io.read_setup("bakery1setup.m")      # or a .toml file -> Experiment
    for step in navbook.io.iter_steps(exp, start=1, steps=None):
        step.k, step.time                  # step number (1-based), master timestamp
        step.sensors[2]                    # list[Reading] of sensor 2 in this step
        r = step.sensors[1][0]
        r.label, r.time, r["data1"], r.data
        step.array(1)                      # fast path: (n_readings, n_fields) of sensor 1

Setup files: the MATLAB form
----------------------------
The toolbox's setup files (``*setup.m``) are read **without executing them**: only
assignments ``params.<a>[.<b>...] = <value>;`` are accepted, with ``%`` comments and any
line endings; values are numbers, strings, matrices ``[a b; c d]``, ``eye/zeros/ones``,
``pi`` and arithmetic (full list in :mod:`navbook.io.matlab`). Anything else is an error
``setup file X, line N: cannot read '<text>'``.

Setup files: the TOML form
--------------------------
The same fields in TOML (file name ending in ``.toml``); top-level keys are the top-level
``params`` fields, tables ``[sensorN]`` and ``[robot]`` the structures, arrays the
vectors and matrices (a matrix is an array of rows). A single top-level table
``[params]`` wrapping everything is also accepted. Example (``sjursflatlinesetup.m``)::

    mastersensid = 2
    windowsize = 11
    alpha = 0.99
    axisvec = [-3, 7, -8, 1.2]

    [sensor1]
    name = "Wheel encoders"
    datafile = "sjursflat.enc"
    label = "E"
    isrelative = 1
    indexstr = "1,2,4,3"
    kl = 0.00005
    kr = 0.00005

    [sensor2]
    datafile = "sjursflat.scn"
    label = "S"
    indexstr = "1,2,3,4:2:end,5:2:end"
    extractionfnc = "extractlines"
    rs = 8.0
    anglereso = 0.008726646259971648   # TOML has no pi: write the number
    stdrho = 0.03
    xs = [0.2945, 0, 0]

    [robot]
    class = "robotdd"
    b = 0.396
    rl = 0.038
    rr = 0.038
    C = [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]]

Fields, defaults and validation
-------------------------------
Typed into :class:`SensorSettings`, :class:`RobotSettings` and :class:`AlgorithmParams`
(unknown fields are kept in their ``extra`` dicts). Defaults: sensor ``name ''``,
``isrelative 0`` (the manual's name ``isabsolute`` is accepted as an alias),
``tdownsample 1``, ``sdownsample 1``, ``extractionfnc ''``, ``xs`` zeros; robot ``x``
zeros, ``C`` zeros, ``rl = rr = 0.08``, ``b = 0.4``; algorithm parameters ``None``.
Checked on load, each failure naming the file, line and field (and besides the rules
below, every number within the sensible range of ``navbook.io.setup.LIMITS``: finite,
above a tiny floor, below a large ceiling, e.g. ``b`` in [1e-3, 100] m, ``kl`` in
[0, 10] m, ``C`` entries within 1e8; ``formtype`` exactly 0..5): ``alpha``/``fusealpha``
in (0, 1); ``rs``, ``stdrho``, ``anglereso``, ``minlength``, ``beaconthreshdist``,
``threshfidel``, ``b``, ``rl``, ``rr``, ``tdownsample``, ``sdownsample``, ``minnpoints``
positive (``ignoredist``, ``compensa``, ``compensr``, ``kl``, ``kr`` >= 0); ``windowsize``
odd and >= 3; ``x``/``xs`` of length 3; ``C`` 3x3 symmetric PSD, ``Cb`` 2x2 symmetric
positive definite (beacon extraction inverts it); the master sensor exists; sensors
numbered 1..n; index strings parse and map a timestamp; data files exist (resolved
relative to the setup file). Whether an ``extractionfnc`` is registered is not checked
here (see below).

SLAM prerequisites
------------------
Reading accepts partial setups that ``navbook import`` and ``rawdata`` can still use.
What SLAM needs on top -- what the robot class asks of its odometry sensor (for
``robotdd``: sensor 1 mapping the two wheel angles as scalar fields,
``sensor1.kl``/``kr``), ``alpha`` when a sensor has an ``extractionfnc``, a registered
extraction function and the parameters it declares in its ``requires`` attribute -- is
checked by :func:`navbook.slam.check_slam`; :func:`navbook.slam.slam_problems` lists the
gaps without raising. This layer knows neither robots nor extractors: reading a setup
file never depends on what is registered.
:meth:`Experiment.with_overrides` refuses a field name that is neither a toolbox field
nor in the setup (``aplha``: "did you mean 'alpha'?") unless ``allow_new=True``.

Data files and index strings
----------------------------
See :mod:`navbook.io.data` (stepping rules) and :mod:`navbook.io.indexstr` (the safe
index-expression evaluator). All errors are :class:`NavbookInputError` subclasses; files
that cannot be read (permissions, folders, other operating-system errors) too, except a
missing setup file (``FileNotFoundError``).

Two rules are stricter than the original toolbox, so that a damaged file is an error
naming file, line and token rather than a silently different run: (1) when every sensor
reading a file has a label, a line starting with a number is an error ("the line has no
label"; the original skips it -- it is almost always a reading that lost its label, and
skipping it would move the step boundaries); (2) numbers are MATLAB's: no ``_`` digit
separators, and every token of every line a sensor reads must be a finite number of
sane magnitude (no ``inf``, ``nan``, ``1e300``); (3) every sensor's timestamps must not
decrease. Details in :mod:`navbook.io.data`.

Bounds
------
Setup files must be regular files of at most 1 MiB (``MAX_SETUP_BYTES``); their values
are bounded in size and in the work to compute them (:mod:`navbook.io.matlab`); numbers
must lie in physically sensible ranges (``navbook.io.setup.LIMITS``). Error messages
quote at most a short printable excerpt of any input (:func:`navbook.io.errors.excerpt`).
"""

from __future__ import annotations

from navbook.io.data import (
    Reading,
    SensorData,
    Step,
    StepIterator,
    count_steps,
    iter_steps,
    load_sensor_data,
    read_steps,
)
from navbook.io.errors import (
    DataFileError,
    DatasetChecksumError,
    DatasetNotFoundError,
    IndexStringError,
    NavbookInputError,
    SetupFileError,
)
from navbook.io.indexstr import IndexString, parse_index_string
from navbook.io.matlab import parse_matlab_setup
from navbook.io.setup import (
    KNOWN_EXTRACTORS,
    AlgorithmParams,
    Experiment,
    RobotSettings,
    SensorSettings,
    read_setup,
)

__all__ = [
    "read_setup",
    "iter_steps",
    "read_steps",
    "count_steps",
    "load_sensor_data",
    "Experiment",
    "SensorSettings",
    "RobotSettings",
    "AlgorithmParams",
    "Step",
    "StepIterator",
    "Reading",
    "SensorData",
    "IndexString",
    "parse_index_string",
    "parse_matlab_setup",
    "KNOWN_EXTRACTORS",
    "NavbookInputError",
    "SetupFileError",
    "IndexStringError",
    "DataFileError",
    "DatasetNotFoundError",
    "DatasetChecksumError",
]
