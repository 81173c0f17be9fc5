"""The heat map of an illuminance grid (matplotlib): false colour in lux, iso-lux lines, the figures, the fixtures."""

import numpy as np

__all__ = ['heat_map', 'iso_levels']


def iso_levels(low, high, count=7):
    """About ``count`` round iso-lux levels (1, 2, 2.5, 5 x 10^k lx) strictly between ``low`` and ``high``."""
    if not high > low:
        return []
    raw = (high - low) / count
    base = 10 ** np.floor(np.log10(raw))
    step = next(base * m for m in (1, 2, 2.5, 5, 10) if base * m >= raw)
    levels = np.arange(np.ceil(low / step) * step, high, step)
    return [float(x) for x in levels if low < x < high]


def heat_map(grid, output=None, title=None, ax=None):
    """Draw ``grid`` (a :class:`~mi_quadspot.lux.grid.LuxGrid`): the lux as false colour with a labelled colour
    bar, labelled iso-lux lines, min / mean / max and the uniformities in the legend, the fixtures
    (projected onto the plane) and the shapes' outlines. Saves a PNG to ``output`` when given;
    returns the figure."""
    import matplotlib
    if ax is None:
        matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    lux = grid.lux
    figures = grid.figures()
    if ax is None:
        span_u, span_v = grid.region[2] - grid.region[0], grid.region[3] - grid.region[1]
        width = 9.0
        fig, ax = plt.subplots(figsize=(width, max(4.0, min(10.0, (width - 1.5) * span_v / span_u + 2.2))))
    else:
        fig = ax.figure
    du = grid.u[1] - grid.u[0] if len(grid.u) > 1 else grid.spacing
    dv = grid.v[1] - grid.v[0] if len(grid.v) > 1 else grid.spacing
    extent = (grid.u[0] - du / 2, grid.u[-1] + du / 2, grid.v[0] - dv / 2, grid.v[-1] + dv / 2)
    image = ax.imshow(lux, origin='lower', extent=extent, cmap='inferno', interpolation='nearest',
                      vmin=0, vmax=max(figures['max'], 1e-12), aspect='equal')
    from mpl_toolkits.axes_grid1 import make_axes_locatable
    bar = fig.colorbar(image, cax=make_axes_locatable(ax).append_axes('right', size='3%', pad=0.12))
    bar.set_label('illuminance (lx)')
    levels = iso_levels(figures['min'], figures['max'])
    if levels and len(grid.u) > 1 and len(grid.v) > 1:
        iso = ax.contour(grid.u, grid.v, lux, levels=levels, colors='white', linewidths=0.7, alpha=0.85)
        ax.clabel(iso, fmt=lambda x: f'{x:g} lx', fontsize=8, inline=True)
    for u0, v0, u1, v1 in grid.outline:
        ax.add_patch(Rectangle((u0, v0), u1 - u0, v1 - v0, fill=False, ec='0.55', lw=0.8, ls='--'))
    lo_u = min([extent[0]] + [r[0] for r in grid.outline])
    hi_u = max([extent[1]] + [r[2] for r in grid.outline])
    lo_v = min([extent[2]] + [r[1] for r in grid.outline])
    hi_v = max([extent[3]] + [r[3] for r in grid.outline])
    if grid.fixtures is not None and len(grid.fixtures):
        uv = grid.plane.to_plane(grid.fixtures)
        # The view grows to show the fixtures within half the region's size around it (a follow spot
        # far out front would shrink the map); the others are counted in the legend.
        su, sv = extent[1] - extent[0], extent[3] - extent[2]
        near = ((uv[:, 0] > extent[0] - su / 2) & (uv[:, 0] < extent[1] + su / 2)
                & (uv[:, 1] > extent[2] - sv / 2) & (uv[:, 1] < extent[3] + sv / 2))
        outside = f'; {int((~near).sum())} beyond the view' if not near.all() else ''
        ax.plot(uv[near, 0], uv[near, 1], 'o', ms=4 if len(uv) < 200 else 1.5, mfc='#36c9ff', mec='k',
                mew=0.4, ls='none', label=f'fixtures ({len(uv)}, projected{outside})')
        if near.any():
            lo_u, hi_u = min(lo_u, uv[near, 0].min()), max(hi_u, uv[near, 0].max())
            lo_v, hi_v = min(lo_v, uv[near, 1].min()), max(hi_v, uv[near, 1].max())
    pad_u, pad_v = 0.03 * (hi_u - lo_u), 0.03 * (hi_v - lo_v)
    ax.set_xlim(lo_u - pad_u, hi_u + pad_u)
    ax.set_ylim(lo_v - pad_v, hi_v + pad_v)

    def text(x):
        return '-' if x is None else f'{x:.3g}'
    lines = [f"min {figures['min']:.4g} lx", f"mean {figures['mean']:.4g} lx", f"max {figures['max']:.4g} lx",
             f"Emin/Emean {text(figures['uniformity_min_mean'])}",
             f"Emin/Emax {text(figures['uniformity_min_max'])}",
             f"{lux.size:,} points, {grid.spacing:g} m grid"]
    if grid.stderr is not None:
        lines.append(f"indirect: {grid.spp} spp, stderr {np.sqrt(np.mean(grid.stderr ** 2)):.2g} lx rms")
    handles, labels = ax.get_legend_handles_labels()
    from matplotlib.lines import Line2D
    extra = [Line2D([], [], ls='none') for _ in lines]
    ax.legend(handles + extra, labels + lines, loc='upper center', bbox_to_anchor=(0.5, -0.13), fontsize=8,
              ncol=4, handlelength=1.0, frameon=True, borderaxespad=0.0)
    horizontal = grid.plane.horizontal()
    ax.set_xlabel('x (m)' if horizontal else 'u (m, along the plane, horizontal)')
    ax.set_ylabel('y (m)' if horizontal else 'v (m, along the plane)')
    what = 'vertical illuminance toward ' + grid.normal_text if grid.normal_text else 'illuminance'
    method = 'direct (exact)' + (f' + indirect ({grid.spp} spp)' if grid.indirect is not None else '')
    ax.set_title(title or f'{what} on {grid.plane.text or "the plane"}: {method}', fontsize=10)
    fig.tight_layout()
    if output is not None:
        fig.savefig(output, dpi=130, bbox_inches='tight')
        plt.close(fig)
    return fig
