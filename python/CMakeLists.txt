# SPDX-License-Identifier: Apache-2.0
# The Python client of the control socket: the `joule` module, standard library only, installed
# where Debian's python3 finds it.
set(JOULE_PYTHON_DIR "lib/python3/dist-packages" CACHE STRING
    "Where the joule Python module is installed, relative to the prefix")
install(DIRECTORY joule DESTINATION ${JOULE_PYTHON_DIR} FILES_MATCHING PATTERN "*.py" PATTERN "__pycache__" EXCLUDE)
