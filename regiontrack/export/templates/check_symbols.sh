#!/bin/sh
# check_symbols.sh NM PRECISION OBJECT... - fail if an object needs the heap or,
# in a float build, double-precision math (libm double functions or the
# __aeabi_d* / __*df* soft-double helpers of libgcc).  Exported by regiontrack.
nm_tool=$1
precision=$2
shift 2
status=0
for object in "$@"; do
    for symbol in $($nm_tool -u "$object" | awk '{print $NF}'); do
        case "$symbol" in
            malloc|calloc|realloc|free|aligned_alloc|posix_memalign|memalign|valloc|_sbrk|sbrk|_malloc_r|_calloc_r|_realloc_r|_free_r)
                echo "$object: uses $symbol (heap)"; status=1 ;;
        esac
        if [ "$precision" = float ]; then
            case "$symbol" in
                sin|cos|tan|asin|acos|atan|atan2|sinh|cosh|tanh|asinh|acosh|atanh|exp|expm1|log|log1p|log10|log2|pow|sqrt|cbrt|hypot|fabs|fmax|fmin|fmod|floor|ceil|round|trunc|erf|erfc|copysign|remainder)
                    echo "$object: uses $symbol (double-precision libm)"; status=1 ;;
                __aeabi_d*|__aeabi_f2d|__aeabi_l2d|__aeabi_ul2d|__aeabi_i2d|__aeabi_ui2d|__*df3|__*df2|__extendsfdf2|__truncdfsf2|__fix*df*|__float*df)
                    echo "$object: uses $symbol (soft double)"; status=1 ;;
            esac
        fi
    done
done
if [ $status -eq 0 ]; then
    if [ "$precision" = float ]; then
        echo "check-symbols: OK: no heap, no double-precision math in $*"
    else
        echo "check-symbols: OK: no heap in $*"
    fi
fi
exit $status
