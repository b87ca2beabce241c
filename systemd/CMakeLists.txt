# SPDX-License-Identifier: Apache-2.0
# systemd/: the unit, the CAN link for systemd-networkd, the daemon's user, its socket buffers.
install(FILES jouled.service DESTINATION lib/systemd/system)
install(FILES 80-can0.network 80-can1.network DESTINATION lib/systemd/network)
install(FILES joule.sysusers DESTINATION lib/sysusers.d RENAME joule.conf)
install(FILES 60-joule.conf DESTINATION lib/sysctl.d)
