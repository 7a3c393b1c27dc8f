"""PySPH 1.0b2's 2D dam break (WCSPH scheme) at a chosen particle spacing.

The stock example `pysph.examples.dam_break_2d` reads `--dx`, but builds its particles
with the module-level `h` and `m` of dx = 0.03, whatever `--dx` says: the smoothing
length (hence the neighbour count and the cost per step) would be wrong at any other
spacing. This subclass sets h = hdx * dx and m = dx**2 * rho0 from the given spacing.
"""

from pysph.base.utils import get_particle_array
from pysph.examples import dam_break_2d as stock
from pysph.tools.geometry import get_2d_block, get_2d_tank


class MatchedDamBreak2D(stock.DamBreak2D):
    def create_particles(self):
        h = self.hdx * self.dx
        m = self.dx**2 * stock.ro
        xt, yt = get_2d_tank(
            dx=self.dx,
            length=stock.container_width,
            height=stock.container_height,
            base_center=[2, 0],
            num_layers=4,
        )
        xf, yf = get_2d_block(
            dx=self.dx,
            length=stock.fluid_column_width,
            height=stock.fluid_column_height,
            center=[0.5, 1],
        )
        xf += self.dx
        yf += self.dx
        fluid = get_particle_array(name="fluid", x=xf, y=yf, h=h, m=m, rho=stock.ro)
        boundary = get_particle_array(name="boundary", x=xt, y=yt, h=h, m=m, rho=stock.ro)
        self.scheme.setup_properties([fluid, boundary])
        print(f"matched: dx = {self.dx}, h = {h}, m = {m}, fluid = {fluid.get_number_of_particles()}, "
              f"boundary = {boundary.get_number_of_particles()}")
        return [fluid, boundary]


if __name__ == "__main__":
    MatchedDamBreak2D().run()
