"""Building WallMo's three FMUs and the SSP: the library behind ``build_fmus.py`` and ``wallmo build``.

* :mod:`.sources`: where the core and fmus/ and ssp/ are (a checkout's, or a wheel's copies),
  and where the build goes.
* :mod:`.bundle`: what goes into an FMU's resources/ (the core modules its slave reaches, the
  shared helpers, the staged slave) and the check that it needs only the standard library.
* :mod:`.reach`: which core modules an FMU bundles (its slave's CORE_MODULES, checked against
  its ``core.<name>`` uses, and what they import).
* :mod:`.defaults`: an FMU's defaults (the default scenario's start values, its DefaultExperiment).
* :mod:`.loaders`: the slaves and the bundled core imported in the build's process.
* :mod:`.model_description`: pythonfmu's modelDescription.xml completed (units, ranges, ...).
* :mod:`.ssd`: ssp/ generated from the slaves and the scenarios; the SSP archive packed.
* :mod:`.runtime`: the CPython runtime a portable FMU carries, one module per platform
  (:mod:`.runtime_linux`, :mod:`.runtime_windows`); :mod:`.stdlib_cut` finds the standard
  library modules the bundle imports, for both (:mod:`.runtime_linux_stdlib` gives it the build's
  library), :mod:`.python_embed` downloads and caches
  the Windows embeddable CPython and Microsoft's C++ runtime.
* :mod:`.documentation`: an FMU's documentation/index.html, its readme as HTML.
* :mod:`.incremental`: build_fmu and build_all, deterministic and incremental.

The run-time SSP functions (parameter sets, checks, profile embedding) are :mod:`wallmo.system.ssp.format`.
"""
from .bundle import (BUNDLE_INIT, CORE_DIR, CORE_MODULES, DEFAULTS_FILE, MANIFEST, SLAVE_IMPORTS,  # noqa: F401
                     SUPPORT_IMPORT, bundle_summary, bundled_modules, core_bundle_id, core_files, import_problems,
                     module_name, stage_slave_source, support_module_name)
from .defaults import defaults_json, fmu_defaults  # noqa: F401
from .documentation import INDEX_HTML, index_html  # noqa: F401
from .incremental import SSP_NAME, STATE_FILE, build_all, build_fmu, file_sha256, fmu_inputs_hash  # noqa: F401
from .loaders import initial_dependencies, load_bundled_core, load_slave, load_support, variables  # noqa: F401
from .model_description import UNITS, UnitDef, postprocess_model_description  # noqa: F401
from .sources import (BUILD_ROOT, CHECKOUT, CORE_SRC, FMI_STATUS_SRC, READMES, ROOT, SLAVES, SSP_SRC,  # noqa: F401
                      SUPPORT, require_sources)
from .ssd import SSV_SCENARIOS, connections, pack_ssp, ssd_text, ssp_sources, sync_ssp_sources  # noqa: F401
