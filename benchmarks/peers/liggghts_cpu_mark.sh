#!/bin/sh
# Called by liggghts_peritriax.in through LIGGGHTS' `shell` command just before and after
# the timed run: writes the CPU time (utime stime, clock ticks) of the liggghts process,
# the nearest ancestor named liggghts, to cpu_$1.txt in the working directory.
p=$PPID
while [ "$p" -gt 1 ] && [ "$(cat /proc/$p/comm 2>/dev/null)" != "liggghts" ]; do
    p=$(awk '{print $4}' /proc/$p/stat)
done
awk -v tck="$(getconf CLK_TCK)" '{print $14, $15, tck}' /proc/$p/stat > "cpu_$1.txt"
