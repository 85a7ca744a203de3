"""ZC706 (XC7Z045-2FFG900C) platform for Amaranth, in the style of amaranth-boards.

amaranth-boards 0.0.21 has no ZC706, so the project defines it, modelled on
`amaranth_boards/kc705.py`. It covers the PL-side user I/O of the board (UG954): the 200 MHz
system clock, the Si570 user clock, the user SMA clock, the CPU_RESET button, four user LEDs,
three push buttons, the 4-position DIP switch, the main I2C bus, the PMOD header J58 and the XADC
header's four GPIO pins (as connectors).

Every pin and I/O standard below was cross-checked between at least two independent public pin
tables (the sources are named at each group):

  [litex]   litex-hub/litex-boards   litex_boards/platforms/xilinx_zc706.py
  [adi]     analogdevicesinc/hdl     projects/common/zc706/zc706_system_constr.xdc
  [poc]     VLSI-EDA/PoC             ucf/ZC706/*.xdc (one file per group, named below)

Left out because they could not be confirmed by two sources (or the sources disagree):
the fan controller (AB19 / AA19: [litex] says LVCMOS18, [poc] FanControl.xdc LVCMOS25), the PL
DDR3 SODIMM, HDMI, the FMC HPC / LPC connectors, the XADC analog inputs, PCIe, SFP+ and the GTX
reference clocks (each in one source only). The board has no second PL PMOD header: every ZC706
source names PMOD1_0..7 (J58) only. The USB-UART reaches the PS (MIO 48/49), not the PL, so there
is no PL UART resource.

The accelerator itself uses none of these pins (the Zynq PS drives it over AXI); the board flow
is `python -m hw.host.vivado` (a Vivado block-design project), which takes the part name from
this class and, for top-level ports mapped to resources with `--pin`, the LOC / IOSTANDARD.
A PL-only Amaranth design builds the usual way: `ZC706Platform().build(Blinky())`.
"""
import os
import subprocess

from amaranth.build import Attrs, Clock, Connector, DiffPairs, Pins, Resource
from amaranth.vendor import XilinxPlatform
from amaranth_boards.resources import (ButtonResources, I2CResource, LEDResources,
                                       SwitchResources)

__all__ = ["ZC706Platform"]


class ZC706Platform(XilinxPlatform):
    device = "xc7z045"
    package = "ffg900"
    speed = "2"
    default_clk = "sysclk"
    resources = [
        # 200 MHz system clock, SiT9102 (U64), bank 34 (HP). [litex] clk200 H9 / G9 LVDS,
        # [poc] Clock.SystemClock.xdc H9 / G9 LVDS.
        Resource("sysclk", 0, DiffPairs("H9", "G9", dir="i"), Clock(200e6),
                 Attrs(IOSTANDARD="LVDS")),

        # Si570 programmable user clock (U37), 156.25 MHz at power-up ([poc] "Default Freq:
        # 156.250 MHz"; reprogrammable over I2C). [litex] usrclk AF14 / AG14 LVDS_25,
        # [poc] Clock.ProgUserClock.xdc AF14 / AG14 LVDS_25.
        Resource("si570_clk", 0, DiffPairs("AF14", "AG14", dir="i"), Clock(156.25e6),
                 Attrs(IOSTANDARD="LVDS_25")),

        # User SMA clock input J67 / J68 (no fixed frequency). [litex] user_sma_clock
        # AD18 / AD19 LVDS_25 DIFF_TERM, [poc] Clock.SMAClock.xdc AD18 / AD19 LVDS_25.
        Resource("user_sma_clock", 0, DiffPairs("AD18", "AD19", dir="i"),
                 Attrs(IOSTANDARD="LVDS_25", DIFF_TERM="TRUE")),

        # CPU_RESET push button SW13, active high (external pull-down, [poc]).
        # [litex] cpu_reset A8 LVCMOS15, [poc] GPIO.Button.Special.xdc A8 LVCMOS15.
        Resource("cpu_reset", 0, Pins("A8", dir="i"), Attrs(IOSTANDARD="LVCMOS15")),

        # User LEDs, active high: 0 = GPIO_LED_LEFT (DS8), 1 = GPIO_LED_CENTER (DS9),
        # 2 = GPIO_LED_RIGHT (DS10), 3 = GPIO_LED_0 (DS35); the numbering follows [litex] and
        # [adi]. [litex] user_led Y21 G2 W21 A17, [adi] GPIO_LED_* the same pins and standards,
        # [poc] GPIO.LED.xdc the same four pins and standards (numbered the other way round).
        # Banks 11 / 13 run at 2.5 V, bank 33 / 35 at 1.5 V: two I/O standards.
        *LEDResources(pins={0: "Y21", 2: "W21"}, attrs=Attrs(IOSTANDARD="LVCMOS25")),
        *LEDResources(pins={1: "G2", 3: "A17"}, attrs=Attrs(IOSTANDARD="LVCMOS15")),

        # Push buttons, active high (external pull-downs, [poc]): 0 = GPIO_SW_LEFT (SW7),
        # 1 = GPIO_SW_CENTER (SW9), 2 = GPIO_SW_RIGHT (SW8). [litex] user_btn_l/c/r
        # AK25 K15 R27, [adi] GPIO_SW_* the same, [poc] GPIO.Button.Cursor.xdc the same.
        *ButtonResources(pins={0: "AK25", 2: "R27"}, attrs=Attrs(IOSTANDARD="LVCMOS25")),
        *ButtonResources(pins={1: "K15"}, attrs=Attrs(IOSTANDARD="LVCMOS15")),

        # 4-position DIP switch SW12, GPIO_DIP_SW0..3. [litex] user_dip_btn AB17 AC16 AC17
        # AJ13 LVCMOS25, [adi] GPIO_DIP_SW0..3 the same pins and standard.
        *SwitchResources(pins="AB17 AC16 AC17 AJ13", attrs=Attrs(IOSTANDARD="LVCMOS25")),

        # Main I2C bus (behind the PCA9548 switch U65 at 0x74: Si570, HDMI, EEPROM, port
        # expander, RTC / Si5324, FMC HPC, FMC LPC, PMBus). [litex] i2c AJ14 / AJ18 LVCMOS25,
        # [adi] iic_scl / iic_sda the same, [poc] Bus.IIC.xdc the same.
        I2CResource(0, scl="AJ14", sda="AJ18", attrs=Attrs(IOSTANDARD="LVCMOS25")),
    ]
    connectors = [
        # PMOD header J58 (2 x 6, level shifted to 3.3 V by a TXS0108E, FPGA side 2.5 V: use
        # IOSTANDARD LVCMOS25). PMOD1_0..3 are J58.1, 3, 5, 7 and PMOD1_4..7 J58.2, 4, 6, 8
        # ([poc] PMOD.Port1.xdc, which prints J58.6 for PMOD1_3, evidently J58.7); in Pmod
        # numbering (1-4 signals, 5 GND, 6 VCC on one row, 7-10, 11, 12 on the other) that is
        # pins 1-4 and 7-10, as listed here. [litex] pmod1 AJ21 AK21 AB21 AB16 Y20 AA20 AC18
        # AC19 (same order), [poc] PMOD.Port1.xdc the same pins, LVCMOS25.
        Connector("pmod", 0, "AJ21 AK21 AB21 AB16 - - Y20 AA20 AC18 AC19 - -"),

        # XADC header J63, its four digital GPIO pins (bank 35, 1.5 V: IOSTANDARD LVCMOS15).
        # [litex] XADC GPIO_0..3 H14 J15 J16 J14, [adi] XADC_GPIO_0..3 the same, LVCMOS15.
        Connector("xadc", 0, {"gpio0": "H14", "gpio1": "J15", "gpio2": "J16", "gpio3": "J14"}),
    ]

    def toolchain_program(self, products, name, **kwargs):
        # The board's USB-JTAG (Digilent SMT2-NC module); openFPGALoader has a "zc706" board
        # entry (the one [litex] programs with).
        tool = os.environ.get("OPENFPGALOADER", "openFPGALoader")
        with products.extract("{}.bit".format(name)) as bitstream_filename:
            subprocess.check_call([tool, "-b", "zc706", bitstream_filename])


if __name__ == "__main__":
    from amaranth_boards.test.blinky import Blinky
    ZC706Platform().build(Blinky(), do_program=True)
