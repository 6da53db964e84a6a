# count_region.awk - count executed instructions between the rt_region_begin and
# rt_region_end markers in a "qemu -singlestep -d exec,nochain" log (one line per
# instruction, the symbol name last).  The first region is empty (marker cost).
# Exported by regiontrack.
{ s = $NF }
s == "rt_region_begin" && !inside { inside = 1; count = 0; next }
inside && s == "rt_region_end" { counts[n++] = count; inside = 0; next }
inside { count++ }
END {
    if (n < 2) { print "error: expected two marked regions, found " n; exit 1 }
    printf "marker_overhead=%d region=%d instructions_per_call=%d\n", counts[0], counts[1], counts[1] - counts[0]
}
