# SPDX-License-Identifier: Apache-2.0
# contrib/: what integrates joule with the rest of the machine: bash completion for joulectl and a
# Grafana dashboard for the metrics.
install(FILES joulectl.bash-completion DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions
  RENAME joulectl)
install(FILES grafana-joule.json DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/joule)
