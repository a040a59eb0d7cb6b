"""Install rules for the apf_msgs_py ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'apf_msgs_py'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/dds', glob('dds/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='APF quadrotor maintainers',
    maintainer_email='maintainers@apf-quadrotor.invalid',
    description=(
        'Interface contract of the APF quadrotor graph: topic names, QoS, frames '
        'and validated message conversions.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'graph_recorder = apf_msgs_py.recorder:main',
            'component_container = apf_msgs_py.container:main',
            'fleet_commander = apf_msgs_py.fleet:main',
        ],
    },
)
