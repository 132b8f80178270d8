#!/bin/sh
# PID 1 of the User-Mode Linux guest that tests/e2e/harness.py boots (see docs/testing.md).
# The guest's root is the host's file system (hostfs), so the job folder the harness made
# is at the same path here; the kernel passes TYREWATCH_JOB and TYREWATCH_GUEST_TIMEOUT
# from its command line as environment.  The harness reads everything back from files in
# the job folder: the UML process's own exit status says nothing about the guest's.
PATH=/usr/sbin:/usr/bin:/sbin:/bin
export PATH
job=$TYREWATCH_JOB

now() { date +%s.%N; }

# No `set -e`: PID 1 exiting panics the kernel and loses the status, so every path must
# reach the power-off below.
power_off() {
    sync
    halt -f -p
    # Only if halt is missing or refuses: the guest must not outlive its job.
    echo o >/proc/sysrq-trigger
    sleep 5
}

if [ -z "$job" ] || [ ! -d "$job" ]; then
    echo "guest_init: TYREWATCH_JOB is not a folder: '$job'"
    power_off
fi

now >"$job/t_init"
exec >"$job/init.log" 2>&1 </dev/null

fail() {
    echo "guest_init: $*"
    echo "$*" >"$job/setup_error"
    power_off
}

mount -t proc proc /proc || fail "cannot mount /proc"
mount -t sysfs sysfs /sys || fail "cannot mount /sys"
# /dev is the guest's own devtmpfs, so this tmpfs hides no host file; Python's
# multiprocessing needs /dev/shm for its semaphores.
mkdir -p /dev/shm && mount -t tmpfs -o mode=1777 shm /dev/shm || fail "cannot mount /dev/shm"

# modprobe would need a /lib/modules tree for this kernel, which the host does not have.
modules=/usr/lib/uml/modules/$(uname -r)/kernel
for module in drivers/net/can/dev/can-dev.ko net/can/can.ko net/can/can-raw.ko \
        drivers/net/can/vcan.ko net/can/can-bcm.ko net/can/j1939/can-j1939.ko; do
    insmod "$modules/$module" || fail "insmod $modules/$module failed"
done
for link in vcan0 vcan1; do
    ip link add dev "$link" type vcan && ip link set up "$link" || fail "cannot create $link"
done
# For tests that talk to a local service over TCP/UDP.
ip link set up lo || fail "cannot bring up lo"
# The receive-buffer cap docs/deploy.md sets on a truck (Linux's default, 212 992 bytes,
# holds 0.9 s of the daemon tests' drive): the daemon's SO_RCVBUF of 1 MiB then holds ~8 s,
# so a guest stalled by a busy host delays frames rather than losing them.
echo 1048576 >/proc/sys/net/core/rmem_max || fail "cannot set net.core.rmem_max"
ip -brief link

now >"$job/t_run_start"
# The harness's own timeout is the backstop; this one lets the job's output and status
# reach the files before the guest goes down.  env -i: the command gets the environment
# run.sh sets and nothing of the kernel's (TERM=linux, HOME=/, the boot parameters).
timeout -k 10 "${TYREWATCH_GUEST_TIMEOUT:-270}" env -i /bin/sh "$job/run.sh" >"$job/output.txt" 2>&1
echo $? >"$job/status.tmp" && mv "$job/status.tmp" "$job/status"
now >"$job/t_run_end"
power_off
